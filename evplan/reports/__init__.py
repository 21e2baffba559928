"""Reports: figures and PDF pages made from result DataFrames (matplotlib lives only here)."""
