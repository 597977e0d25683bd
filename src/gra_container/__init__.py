"""The four nodes of the graph in one process (``gra-sil run --compose``): still separate rclpy
nodes talking over DDS, without a transport between them."""
