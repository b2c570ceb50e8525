"""Effects the canonical model lacks (MODEL-SPEC section 7), one module each."""
