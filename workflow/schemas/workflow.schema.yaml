$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Settings of the Snakemake workflow itself (the `workflow` section of the
  config; the simulator ignores it). The cdem sections (material, scene, mesh,
  numerics) are checked against cdem's own schema, src/cdem/config.schema.json.
type: object
properties:
  workflow:
    type: object
    default: {}
    additionalProperties: false
    properties:
      results:
        type: string
        minLength: 1
        default: results
        description: Directory that receives every output, log and benchmark.
      threads_per_run:
        type: integer
        minimum: 1
        default: 1
        description: >
          Threads of one simulation (numba's thread count). 1 lets two
          velocities run side by side on 2 cores; numba pays off above ~10k tets.
      warmup_element_size:
        type: number
        exclusiveMinimum: 0
        default: 0.004
        description: Element size [m] of the tiny mesh the numba warm-up run uses.
      warmup_duration:
        type: number
        exclusiveMinimum: 0
        default: 2.0e-7
        description: Simulated time [s] of the numba warm-up run.
