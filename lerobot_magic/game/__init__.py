"""The MAGIC game: the coupling-aware online fine-tune loop (`magic-finetune`)."""
