"""Motion capture data: the CMU database reader and its fixed train / validation / test split."""
