"""LTL: formula AST, Spot-syntax parser and printer, NNF, simplification, classification."""
