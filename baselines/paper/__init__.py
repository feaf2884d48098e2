"""The paper's figures and the quick looks: ``cobot fly``, ``cobot approach`` (Fig. 6), ``cobot
estimate`` (Fig. 8), ``cobot demo``.
"""
