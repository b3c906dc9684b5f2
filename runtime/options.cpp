namespace sr {}
