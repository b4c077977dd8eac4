"""Result files: atomic batches of npz arrays and JSON metadata, written whole or not at all."""
