"""Pictures of trees: DOT text and Graphviz, begun early for the plain `btuf render`."""
