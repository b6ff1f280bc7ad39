"""Pictures of bodies, points and motion."""
