"""Dataset mappers: a record to the model's input (:mod:`.dataset_mapper`), and the panoptic PNG
codec the training side reads with (:mod:`.panoptic_codec`)."""
