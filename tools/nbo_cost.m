function [J, trace_terms, comm_terms, ectg_terms] = nbo_cost (u, d)
  % NBO cost of docs/model.md (9), the paper's fmincon formulation, in Octave (mirror of
  % nbo_casadi/reference.py nbo_cost; written for tools/fmincon_compare.py).
  %
  %   u  N x H x 2 controls (f, phi) of every UAV, single shooting
  %   d  struct decoded from the JSON that fmincon_compare.py writes (see nbo_fmincon.m)
  %
  %   s_{k+1}  = kin(s_k, a_k),  V' = min(max(V + f T, Vmin), Vmax)  (clip in the simulation)
  %   xi_{k+1} = F xi_k,  P- = F P F' + Q
  %   P+ = update(P-, R(xi_{k+1}, s^j_{k+1})) for each booked sensor j, Pd of it with a
  %        sensor that misses and a sensing-aware plan (P- - Pd (P- - update(P-)), pd_of;
  %        with clutter q2 instead of Pd, share_of)
  %   P+ = update(P+, R(xi_{l_k}, s^{g_k}_{l_k})) if a message (g_k, l_k) has a path: booked
  %        at node k + 1 + d.delay, d.keep = 1 - p of it (P+ - keep (P+ - update(P+))); after
  %        the horizon in the end covariance the ECTG starts from
  %   J  = sum_k [ sum_m trace(P+_{m,k+1}) + beta alpha D_k ] + sum_m ECTG_m
  %   ECTG_m = w sum_{j=1}^{n_m} trace(F^j P+_{m,H} F^j' + Q(jT))  (d.ectg_weight = w;
  %   n_m the soft-minimum UAV-to-target distance at node H over Vmax T; real n_m through
  %   Faulhaber's sums of the cubic in j, here evaluated term by term)
  % Plan nodes are 0-based in the comments (node 0 = now); Octave arrays are 1-based.
  N = size (d.uav_states, 1);
  H = size (u, 2);
  M = size (d.track_means, 1);
  L = d.L;
  T = d.T;
  F = eye (4);  F(1, 3) = T;  F(2, 4) = T;
  Q = d.q_tilde * [T^3/3, 0, T^2/2, 0; 0, T^3/3, 0, T^2/2; T^2/2, 0, T, 0; 0, T^2/2, 0, T];

  % UAV positions at every node the cost reads: ux(n + L + 1, j) for n = -L..H (n < 0: the
  % known history, d.uav_history is L x N x 2)
  ux = zeros (H + L + 1, N);  uy = zeros (H + L + 1, N);
  if L > 0
    ux(1:L, :) = reshape (d.uav_history(:, :, 1), L, N);
    uy(1:L, :) = reshape (d.uav_history(:, :, 2), L, N);
  end
  for j = 1:N
    s = d.uav_states(j, :);
    ux(L + 1, j) = s(1);  uy(L + 1, j) = s(2);
    for k = 1:H
      f = u(j, k, 1);  phi = u(j, k, 2);
      s = [s(1) + s(3) * T * cos(s(4)), s(2) + s(3) * T * sin(s(4)), ...
           min(max(s(3) + f * T, d.v_min), d.v_max), s(4) + d.g * T * tan(phi) / s(3)];
      ux(L + k + 1, j) = s(1);  uy(L + k + 1, j) = s(2);
    end
  end

  % Dijkstra length (Floyd-Warshall on N nodes) at each plan step; NaN = no path
  lengths = nan (1, H);
  for k = 1:H
    g = d.sequence(k, 1);
    if g == 0
      continue;
    end
    x = ux(L + k, :);  y = uy(L + k, :);   % node k - 1
    W = sqrt ((x' - x).^2 + (y' - y).^2);
    W(W >= d.comm_range) = inf;
    W(1:N + 1:end) = 0;
    for c = 1:N
      W = min (W, W(:, c) + W(c, :));
    end
    if isfinite (W(d.agent, g))
      lengths(k) = W(d.agent, g);
    end
  end

  % every sensor geometry the cost reads, once: target m at node n (n < 0: its known
  % history) seen from UAV j at node n, for n = -L..H (row n + L + 1)
  nodes = H + L + 1;
  xi = zeros (M, 4, H + 1);             % xi(m, :, n + 1): track m's predicted mean at node n
  xi(:, :, 1) = d.track_means;
  for n = 1:H
    xi(:, :, n + 1) = xi(:, :, n) * F';
  end
  tx = zeros (nodes, M);  ty = zeros (nodes, M);
  if L > 0
    tx(1:L, :) = reshape (d.track_history(:, :, 1), L, M);
    ty(1:L, :) = reshape (d.track_history(:, :, 2), L, M);
  end
  tx(L + 1:end, :) = reshape (xi(:, 1, :), M, H + 1)';
  ty(L + 1:end, :) = reshape (xi(:, 2, :), M, H + 1)';
  [R11, R12, R22, PD] = sensor_geometry (tx, ty, ux, uy, d);

  trace_terms = zeros (M, H);
  ectg_terms = zeros (M, 1);
  for m = 1:M
    P = reshape (d.track_covs(m, :, :), 4, 4);
    for k = 1:H                         % plan step k - 1
      P = F * P * F' + Q;
      for j = 1:N
        if d.sense(j)
          R = [R11(L + k + 1, m, j), R12(L + k + 1, m, j); R12(L + k + 1, m, j), R22(L + k + 1, m, j)];
          Pu = kupdate (P, R);
          if d.pd_booked
            P = P - share_of (P, R, PD(L + k + 1, m, j), d) * (P - Pu);
          else                          % a sensor that sees everything: the whole update
            P = Pu;
          end
        end
      end
      sent = k - d.delay;               % the plan step whose message arrives now
      if sent >= 1
        P = booked (P, sent, m, lengths, d, R11, R12, R22, PD);
      end
      trace_terms(m, k) = trace (P);
    end
    if d.ectg_weight > 0
      for sent = max (H - d.delay, 0) + 1:H   % arriving after the horizon: in the ECTG's P
        P = booked (P, sent, m, lengths, d, R11, R12, R22, PD);
      end
      ectg_terms(m) = d.ectg_weight * travel_ectg (P, [tx(end, m), ty(end, m)], ux(end, :), uy(end, :), T, Q, F, d);
    end
  end
  comm_terms = zeros (1, H);
  for k = 1:H
    if d.sequence(k, 1) != 0
      D = lengths(k);
      if isnan (D)
        D = d.no_path_cost;
      end
      comm_terms(k) = d.beta * d.alpha * D;
    end
  end
  J = sum (trace_terms(:)) + sum (comm_terms) + sum (ectg_terms);
end

function P = booked (P, sent, m, lengths, d, R11, R12, R22, PD)
  % d.keep = 1 - p of the update by the message of plan step sent (1-based), if it has one
  g = d.sequence(sent, 1);  lag = d.sequence(sent, 2);
  if g != 0 && ! isnan (lengths(sent))
    r = d.L + sent - lag;               % row of the booked observation's node sent - 1 - lag
    R = [R11(r, m, g), R12(r, m, g); R12(r, m, g), R22(r, m, g)];
    Pu = kupdate (P, R);
    if d.pd_booked                      % expected: arrival, detection
      P = P - d.keep * share_of (P, R, PD(r, m, g), d) * (P - Pu);
    else                                % expected over arrival
      P = P - d.keep * (P - Pu);
    end
  end
end

function c = travel_ectg (P, txy, ux, uy, T, Q, F, d)
  % sum over the travel of the predicted trace, G(j) = trace(F^j P F^j' + Q_j) a cubic in
  % j: its coefficients from G(0..3), then S_p(n) = sum_{j=1}^n j^p for real n; ux, uy the
  % UAVs at node H
  counted = logical (d.ectg_team) | logical (d.sense(:)');
  dist = sqrt ((txy(1) - ux(counted)).^2 + (txy(2) - uy(counted)).^2 + 1);
  n = sum ((dist / (d.v_max * T)).^(-8))^(-1 / 8);
  G = zeros (4, 1);  Pj = P;  Qj = zeros (4);
  for j = 0:3
    G(j + 1) = trace (Pj + Qj);
    Pj = F * Pj * F';  Qj = F * Qj * F' + Q;
  end
  coef = [ones(4, 1), (0:3)', ((0:3)').^2, ((0:3)').^3] \ G;
  S = [n; n * (n + 1) / 2; n * (n + 1) * (2 * n + 1) / 6; (n * (n + 1) / 2)^2];
  c = coef' * S;
end

function [R11, R12, R22, PD] = sensor_geometry (tx, ty, ux, uy, d)
  % R (the ground share of range and angle noise) and the booked Pd of every target m seen
  % by every UAV j at every node: arrays (node, m, j); tx (node, m), ux (node, j)
  nodes = rows (tx);  M = columns (tx);  N = columns (ux);
  dx = repmat (tx, [1, 1, N]) - repmat (reshape (ux, nodes, 1, N), [1, M, 1]);
  dy = repmat (ty, [1, 1, N]) - repmat (reshape (uy, nodes, 1, N), [1, M, 1]);
  ground = dx.^2 + dy.^2;
  var_g = d.range_std_frac^2 * ground + (d.bearing_std * d.altitude)^2;
  var_b = d.bearing_std^2 * (ground + d.altitude^2);
  b = atan2 (dy, dx);  cb = cos (b);  sb = sin (b);
  % R = G diag (var_g, var_b) G', G the rotation by the bearing b
  R11 = cb.^2 .* var_g + sb.^2 .* var_b;
  R12 = cb .* sb .* (var_g - var_b);
  R22 = sb.^2 .* var_g + cb.^2 .* var_b;
  % the booked detection probability: 1 (d.pd_booked = 0), pd0 with no range limit, else
  % pd0 (10 t^3 - 15 t^4 + 6 t^5), t = (R_max - rho) / w clipped to [0, 1], rho the ground
  % range regularised by 1 mm
  if ! d.pd_booked
    PD = ones (size (dx));
  elseif d.max_range == 0
    PD = d.pd0 * ones (size (dx));
  else
    t = min (max ((d.max_range - sqrt (ground + 1e-6)) / d.range_falloff, 0), 1);
    PD = d.pd0 * (10 * t.^3 - 15 * t.^4 + 6 * t.^5);
  end
end

function q = share_of (P, R, pd, d)
  % the booked share of an update: Pd, or with clutter (d.clutter_rate > 0) the PDA
  % information reduction q2 = Pd P_G / (1 + a n max(Pd, 1e-3)^-b), n = lambda gamma
  % sqrt(det S) / R_max^2, S = P(1:2, 1:2) + R, gamma = -2 log(1 - P_G)
  q = pd;
  if d.clutter_rate > 0
    gamma = -2 * log (1 - d.gate_probability);
    n = d.clutter_rate * gamma * sqrt (det (P(1:2, 1:2) + R)) / d.max_range^2;
    q = q * d.gate_probability / (1 + d.q2_a * n * max (q, 1e-3)^(-d.q2_b));
  end
end

function P = kupdate (P, R)
  % P+ = (I - K H) P, K = P H' (H P H' + R)^-1, H = [I 0]
  K = P(:, 1:2) / (P(1:2, 1:2) + R);
  P = P - K * P(1:2, :);
end
