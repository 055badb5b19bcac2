"""TorchRL loss modules the methods compose (PPO + InFeR auxiliary, ITER distillation)."""
