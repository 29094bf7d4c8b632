# The render command: `python -m pipeline.commands.render clips=[a.bvh,b.bvh] out=video.mp4 [key=value ...]`
# (pipeline/commands/render.py; not a DVC stage, so not part of params.yaml).
clips: null            # BVH clips, one panel each (a list, or one path); the first sets the duration
out: null              # output .mp4
wav: null              # audio to mux in (default: the first clip's sibling .wav, unless mute)
mute: false            # no audio even if a sibling .wav exists
gif: null              # also write a GIF thumbnail here
labels: null           # panel labels (default: file names)
fps: 30.0              # video frame rate
seconds: null          # render at most this many seconds
height: 360            # video height in pixels
gif_fps: 10.0
gif_width: 480
gif_seconds: 6.0
