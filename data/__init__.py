"""Shipped data: default flow fields, campaign datasets, trained models; see README.md here."""
