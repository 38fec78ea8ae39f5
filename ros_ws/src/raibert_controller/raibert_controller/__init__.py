"""raibert_controller_node: Raibert's three-part hopping controller applied with the gains it is given."""
