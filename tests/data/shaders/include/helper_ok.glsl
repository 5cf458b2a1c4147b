float helper_ok() { return 2.0; }
