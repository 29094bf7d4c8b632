# The BVH tool: `python -m pipeline.commands.bvh input=IN.bvh output=OUT.bvh [fps=30] [precision=6]`
# (pipeline/commands/bvh.py; not a DVC stage, so not part of params.yaml). Reads, optionally resamples, writes.
input: null            # BVH file to read
output: null           # BVH file to write
fps: null              # resample to this frame rate (null: keep it)
precision: 6           # decimals of the channel values
