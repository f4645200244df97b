function fminsearch_example(service, structure, budget)
% FMINSEARCH_EXAMPLE  Minimize fval of a prfit model with fminsearch (Nelder-Mead).
%
%   fminsearch_example()                          service $PRFIT_SERVICE, 'null:3', 200 evaluations
%   fminsearch_example(service, structure, budget)
%
% fminsearch searches an unbounded z; the map x = lb + (ub - lb) .* (1 + sin(z)) / 2 puts every
% point it tries inside the bounds [lb, ub] of the normalized parameters. The start is the
% deterministic point u = frac(j * golden ratio) of the box (j = 1 .. dim), so runs repeat
% exactly. fminsearch evaluates one point at a time: every evaluation (the printed start included)
% is one batch of one particle.
%
% Prints the start, the best x (17 significant digits) and last
%   best fval <x> after <n> evaluations in <b> batches
%
% Run (Octave), with the MEX file built (client/matlab/README.md) and a server running:
%   octave --no-gui --eval "addpath('client/matlab', 'client/matlab/examples'); fminsearch_example('demo', 'null:3', 200)"
%
% SPDX-License-Identifier: MIT OR Apache-2.0
  if nargin < 1, service = ''; end
  if nargin < 2, structure = 'null:3'; end
  if nargin < 3, budget = 200; end

  p = prfit('connect', service);
  cleanup = onCleanup(@() prfit('close', p));
  m = prfit('load', p, structure);
  [lb, ub, names] = prfit('bounds', p, m);
  fprintf('%s: %d parameters (%s)\n', structure, m.dim, strjoin(names, ', '));

  to_box = @(z) lb + (ub - lb) .* (1 + sin(z)) / 2;
  % Counts the evaluations (a containers.Map is a handle, so the count survives the calls).
  count = containers.Map({'evaluations'}, {0});
  fval_at = @(z) counted_fval(p, m, to_box(z), count);

  u0 = mod((1:m.dim) * 0.6180339887498949, 1);
  z0 = asin(2 * u0 - 1);
  fprintf('start fval=%.17g x=%s\n', fval_at(z0), join_numbers(to_box(z0)));

  options = optimset('MaxFunEvals', budget, 'MaxIter', budget, 'TolX', 1e-10, 'TolFun', 1e-12, 'Display', 'off');
  [z, fval] = fminsearch(fval_at, z0, options);
  x = to_box(z);
  fprintf('best x=%s\n', join_numbers(x));
  n = count('evaluations');
  fprintf('best fval %.17g after %d evaluations in %d batches\n', fval, n, n);
end

function f = counted_fval(p, m, x, count)
  r = prfit('evaluate', p, m, x);
  count('evaluations') = count('evaluations') + 1;
  f = r.fval;
end

function s = join_numbers(v)
  s = strjoin(arrayfun(@(a) sprintf('%.17g', a), v, 'UniformOutput', false), ',');
end
