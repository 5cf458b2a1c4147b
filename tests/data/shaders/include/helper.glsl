// A helper with an error on its line 4.
float helper() {
    return 1.0
        + undeclared_in_helper;
}
