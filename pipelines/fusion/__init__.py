"""Fusing observations across frames into findings: ACIS duplicate rejection (acis), multi-view crack fusion
(multiview, with its robust mean, line distances and lengths) and the same fusion frame by frame (incremental)."""
