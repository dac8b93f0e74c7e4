"""Tests of glso.exec."""
