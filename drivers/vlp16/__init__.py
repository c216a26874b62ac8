"""Velodyne VLP-16: UDP receiver, numpy packet decoder, revolution assembly."""
