"""Independent references and fixtures shared by the tests."""
