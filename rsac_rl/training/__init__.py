"""Training: the Trainer (expert data -> pre-training -> learner loop -> final evaluation), its state,
checkpointing and logging."""
