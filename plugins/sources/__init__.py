"""Handle sources: strokes, skeletons, 3D polylines and suggestive contours become curves."""
