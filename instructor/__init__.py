"""Staff tools: crl-compare, crl-grade, crl-release and the assignment generator."""
