# The shipped segmenter (segmenter-motion's) trained on from its weights with each non-human point's
# loss weighted 3x (docs/model.md "Human segmenter", "A fifth, tried and not kept": a kept non-human
# point costs the network ~3x a dropped human one, but this one lost more recall than it won).
model: segmenter-small-motion
init: shipped
batch_size: 16
steps: 2400
lr: 0.001
weight_decay: 0.0001
warmup_steps: 50
val_every: 600
checkpoint_every: 250
seed: 2
negative_weight: 3.0
