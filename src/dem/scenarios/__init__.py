"""The paper's two DEM tests (Grabowski, Nitka & Tejchman 2021).

* :mod:`.shear_box` -- the direct interface shear test (section 4.1), the public module;
  its parts: :mod:`.shear_config`, :mod:`.shear_prep`, :mod:`.shear_run`, :mod:`.shear_output`;
* :mod:`.triaxial` -- the triaxial test that calibrates the grains (section 3);
* :mod:`.grains` -- the grain and preparation fields both share.

Nothing is imported here: ``import dem.scenarios.shear_box`` loads only what it needs.
"""
