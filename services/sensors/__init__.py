"""Sensor services: the VLP-16 LiDAR and OpenCV cameras."""
