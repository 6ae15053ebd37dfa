"""Pipelines: training-data collection with its label definitions (:mod:`lrmpc.pipelines.collect`) and
the reproduction stages (:mod:`lrmpc.pipelines.reproduce`), built on the evaluation harness."""
