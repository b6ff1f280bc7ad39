# The shipped segmenter (segmenter-motion's) trained on from its weights on six times the scenes it
# was trained on (docs/model.md "Human segmenter", "A fourth, tried and not kept"): it had seen each of its 1,320 training
# sequences ~85 times, and longer training alone did not carry over to unseen scenes.
model: segmenter-small-motion
init: shipped
batch_size: 16
steps: 3600
lr: 0.001
weight_decay: 0.0001
warmup_steps: 50
val_every: 600
checkpoint_every: 250
seed: 1
