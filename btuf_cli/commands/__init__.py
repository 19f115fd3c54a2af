"""btuf's commands, one module per idea; ``base`` holds what they share."""
