"""Training loops: imitation pretraining (pretrain.py) and PPO fine-tuning (finetune.py, with its
config, collector, learner, policy kits and validation)."""
