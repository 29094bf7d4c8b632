# Streaming: `python -m pipeline.commands.stream key=value ...` (docs/streaming.md). Read by the stream command and
# its client only (not a DVC stage, so not part of params.yaml). Every generate option applies as well.
chunk_ms: 20             # audio chunk fed per step, in ms of the file's audio
realtime: false          # feed the file at the speed it plays (true), or as fast as it is generated
send: null               # udp://127.0.0.1:PORT: send each pose as it is made (loopback addresses only)
# Loudness normalisation of a stream: file (the whole file's loudness measured up front: poses equal
# `python -m pipeline.commands.generate`), prefix (measured on the first calibrate_seconds, as a live input must:
# nothing comes out before then), off (no gain).
loudness: file
calibrate_seconds: 3.0
client:                  # python -m pipeline.commands.stream_client key=value
  listen: udp://127.0.0.1:9000
  out: null              # BVH written from the received frames
  timeout_s: 5.0         # give up when no datagram arrives for this long
export:                  # python -m pipeline.commands.export_onnx key=value
  checkpoint: models/all/checkpoint.pt
  out: null              # folder for the .onnx graphs and zeroeggs.json
  opset: 18              # ONNX opset (17 or more; torch's exporter writes 18 natively)
