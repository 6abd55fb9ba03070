"""Field environment, layouts and geometry."""
