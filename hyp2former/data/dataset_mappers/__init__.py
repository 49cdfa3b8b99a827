"""Dataset mappers: a record to the model's input (:mod:`.dataset_mapper`; panoptic PNGs read by
the evaluators' reader, :func:`hyp2former_eval.files.read_id_png`)."""
