"""ios_bridge."""
