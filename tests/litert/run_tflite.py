#!/usr/bin/env python3
"""Runs a .tflite file in the official runtime (ai-edge-litert) with the reference kernels.

Usage: run_tflite.py MODEL.tflite < rows.json
       run_tflite.py --batch < jobs.json
  stdin:  a JSON array of input rows (each row flattened, raw tensor values: floats for a
          float32 input, integers for an int8 input), one inference per row.
  stdout: {"resolver", "input_dtype", "output_dtype", "input_shape", "output_shape",
           "outputs": [[...], ...]}
          with output values printed with repr() precision (float32 values round-trip); a NaN
          or infinite output as the string "nan", "inf" or "-inf".
With --batch, stdin is a JSON array of {"model": PATH, "rows": [...]} and stdout a JSON array
of the results above, one per job (one interpreter start-up for many models).
The reference op resolver (OpResolverType.BUILTIN_REF) is used so that results do not
depend on XNNPACK or optimised kernels. An operator the reference set does not register
(ELU) runs with the builtin kernels without delegates (no XNNPACK) instead; "resolver" in
each result says which. Errors go to stderr with exit status 1.
"""
import json
import math
import sys

import numpy as np
from ai_edge_litert.interpreter import Interpreter, OpResolverType


def json_value(v):
    """A number as JSON has it; a float NaN or infinity (which JSON lacks) as the string
    "nan", "inf" or "-inf"."""
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def interpreter(**model):
    """The interpreter for `model_path=` or `model_content=` with the reference kernels, or,
    where the reference set lacks an operator of the model, the builtin ones without
    delegates; and the resolver's name. fixtures/make_official.py uses it too."""
    try:
        interp = Interpreter(**model, experimental_op_resolver_type=OpResolverType.BUILTIN_REF)
        return interp, "BUILTIN_REF"
    except ValueError as e:
        if "Didn't find op for builtin opcode" not in str(e):
            raise
    interp = Interpreter(
        **model,
        experimental_op_resolver_type=OpResolverType.BUILTIN_WITHOUT_DEFAULT_DELEGATES,
    )
    return interp, "BUILTIN_WITHOUT_DEFAULT_DELEGATES"


def run(model_path, rows):
    interp, resolver = interpreter(model_path=model_path)
    interp.allocate_tensors()
    (inp,) = interp.get_input_details()
    (out,) = interp.get_output_details()
    outputs = []
    for row in rows:
        x = np.asarray(row, dtype=inp["dtype"]).reshape(inp["shape"])
        interp.set_tensor(inp["index"], x)
        interp.invoke()
        y = interp.get_tensor(out["index"]).reshape(-1)
        outputs.append([json_value(v.item()) for v in y])
    return {
        "resolver": resolver,
        "input_dtype": np.dtype(inp["dtype"]).name,
        "output_dtype": np.dtype(out["dtype"]).name,
        "input_shape": [int(d) for d in inp["shape"]],
        "output_shape": [int(d) for d in out["shape"]],
        "outputs": outputs,
    }


def main() -> int:
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    if sys.argv[1] == "--batch":
        jobs = json.load(sys.stdin)
        result = [run(j["model"], j["rows"]) for j in jobs]
    else:
        result = run(sys.argv[1], json.load(sys.stdin))
    json.dump(result, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
