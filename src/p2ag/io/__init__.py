"""Input and output: frame folders, result JSON, overlay images, COCO files."""
