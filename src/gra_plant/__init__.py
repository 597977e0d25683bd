"""Linear aeroelastic aircraft (Eq. 1) with gust input: model builder, gusts and discretisation."""
