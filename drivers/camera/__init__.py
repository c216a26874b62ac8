"""Cameras through OpenCV VideoCapture (device, file or URL), with optional 16-bit depth."""
