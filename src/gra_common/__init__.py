"""Shared contract of gra-sil: topic names, vector layouts, units and configuration helpers."""
