"""Unit tests of linkwire/, the code both programs share."""
