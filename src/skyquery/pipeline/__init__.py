"""The pipeline: flights in, aligned frames and detections out, and the demo that drives it."""
