"""Robot hands: the declarative hand file, MuJoCo model building, checks and scaffolding."""
