"""Pictures of a run: its figures, 3-D scene, interactive viewer and animation."""
