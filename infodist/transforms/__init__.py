"""TorchRL Transforms the methods compose (learned rewards, roll-ins, reward noise)."""
