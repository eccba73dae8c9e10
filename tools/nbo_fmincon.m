function nbo_fmincon (in_file, out_file)
  % Solve one NBO problem with fmincon as the paper did: single shooting over the controls,
  % the speed clip inside the simulation (nbo_cost.m), finite-difference gradients (no
  % gradient supplied; forward differences, MATLAB's default, where optim's own default is
  % central), simple bounds |f| <= f_max, |phi| <= phi_max, no other constraint.
  % Input: the JSON tools/fmincon_compare.py writes; output: JSON with objective (at the
  % solution), start_objective (at the bound-clipped start, so the caller can check that this
  % is the same objective as its own), exitflag, iterations, seconds and the solved controls
  % (N x H x 2).
  % The algorithm is d.algorithm (default "sqp", the paper's). Octave's optim package maps
  % the names MATLAB users write onto its own backends: "sqp" and "interior-point" run
  % lm_feasible (a feasible-iterate Levenberg-Marquardt method), "active-set" runs Octave's
  % core sqp. Gradients are forward finite differences ("FinDiffType", as MATLAB's fmincon
  % takes them by default).
  % Needs Octave >= 7 (jsondecode) and the optim package (pkg load optim) for fmincon.
  d = jsondecode (fileread (in_file));
  u0 = d.controls0;
  sz = size (u0);
  if numel (sz) == 2                    % one plan step: N x 1 x 2 decodes as N x 2
    sz = [sz(1), 1, sz(2)];
    u0 = reshape (u0, sz);
  end
  d.L = 0;
  if isfield (d, "uav_history") && ! isempty (d.uav_history)
    d.L = size (d.uav_history, 1);
  end
  algorithm = "sqp";
  if isfield (d, "algorithm")
    algorithm = d.algorithm;
  end
  lb = zeros (sz);  ub = zeros (sz);
  lb(:, :, 1) = -d.f_max;  ub(:, :, 1) = d.f_max;
  lb(:, :, 2) = -d.phi_max;  ub(:, :, 2) = d.phi_max;
  x0 = min (max (u0(:), lb(:)), ub(:));
  opts = optimset ("Algorithm", algorithm, "MaxIter", 400, "TolFun", 1e-10, "Display", "off", ...
                  "FinDiffType", "forward");
  obj = @(z) nbo_cost (reshape (z, sz), d);
  start_objective = obj (x0);
  t0 = tic ();
  [z, fval, exitflag, output] = fmincon (obj, x0, [], [], [], [], lb(:), ub(:), [], opts);
  seconds = toc (t0);
  iterations = -1;
  if isstruct (output) && isfield (output, "iterations")
    iterations = output.iterations;
  elseif isstruct (output) && isfield (output, "niter")
    iterations = output.niter;
  end
  if isna (exitflag)                    % an unrecognised backend return code
    exitflag = 0;
  end
  res = struct ("objective", fval, "start_objective", start_objective, ...
                "exitflag", exitflag, "iterations", iterations, "seconds", seconds, ...
                "algorithm", algorithm, "controls", reshape (z, sz));
  fid = fopen (out_file, "w");
  fputs (fid, jsonencode (res));
  fclose (fid);
end
