"""traction."""
