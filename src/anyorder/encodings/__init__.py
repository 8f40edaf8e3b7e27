"""Pure translations of coverage questions into solver formulas, and reductions.

Nothing here knows about geometry.  Each encoding returns ``(formula, decoder)``:
the decoder maps a solver model back to item-level answers.
"""
