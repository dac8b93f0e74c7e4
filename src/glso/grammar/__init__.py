"""Graph grammars: design graphs, rewrite rules, grammar files and derivations."""
