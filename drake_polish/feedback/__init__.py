"""Force-feedback models (torch) and their numpy inference."""
