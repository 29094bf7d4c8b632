"""The user commands, one module each: `python -m pipeline.commands.<name> key=value ...` in Hydra's override
grammar (`pipeline.config`), each composing its own file of conf/. Nothing in the library imports a command.

generate (conf/generate/), render (conf/render/), bvh (conf/bvh/), importer, analysis (conf/stats/),
summary (the root config), params (writes params.yaml from conf/), stream and stream_client (conf/stream/),
export_onnx (conf/stream/, `export`).
"""
