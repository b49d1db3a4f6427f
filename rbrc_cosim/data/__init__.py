"""Package data: recorded ground motions with their provenance."""
