"""Link! fleet ground station: potential-field guidance and the linking mission."""
